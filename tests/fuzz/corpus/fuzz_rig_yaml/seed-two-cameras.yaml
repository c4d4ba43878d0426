%YAML:1.0
---
cameras:
   -
      name: cam_00
      role: scanner
      width: 1600
      height: 1200
      K: !!opencv-matrix
         rows: 3
         cols: 3
         dt: d
         data: [ 1500.0, 0.0, 799.5, 0.0, 1500.0, 599.5, 0.0, 0.0, 1.0 ]
      dist: !!opencv-matrix
         rows: 1
         cols: 5
         dt: d
         data: [ -0.1, 0.02, 0.001, -0.001, 0.0 ]
      R: !!opencv-matrix
         rows: 3
         cols: 3
         dt: d
         data: [ 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0 ]
      t: !!opencv-matrix
         rows: 3
         cols: 1
         dt: d
         data: [ 0.0, 0.0, 600.0 ]
   -
      name: cam_01
      role: marker
      width: 640
      height: 480
      K: !!opencv-matrix
         rows: 3
         cols: 3
         dt: d
         data: [ 600.0, 0.0, 319.5, 0.0, 600.0, 239.5, 0.0, 0.0, 1.0 ]
      dist: !!opencv-matrix
         rows: 1
         cols: 5
         dt: d
         data: [ 0.0, 0.0, 0.0, 0.0, 0.0 ]
      R: !!opencv-matrix
         rows: 3
         cols: 3
         dt: d
         data: [ 0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0 ]
      t: !!opencv-matrix
         rows: 3
         cols: 1
         dt: d
         data: [ -100.0, 0.0, 600.0 ]
projector:
   width: 1920
   height: 1080
   K: !!opencv-matrix
      rows: 3
      cols: 3
      dt: d
      data: [ 2000.0, 0.0, 959.5, 0.0, 2000.0, 539.5, 0.0, 0.0, 1.0 ]
   dist: !!opencv-matrix
      rows: 1
      cols: 5
      dt: d
      data: [ 0.0, 0.0, 0.0, 0.0, 0.0 ]
   R: !!opencv-matrix
      rows: 3
      cols: 3
      dt: d
      data: [ 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0 ]
   t: !!opencv-matrix
      rows: 3
      cols: 1
      dt: d
      data: [ 50.0, 0.0, 580.0 ]
calibration:
   rms_px: 0.31
