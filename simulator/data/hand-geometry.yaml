# The simulator's synthetic right hand in its reference pose (pose 0), world coordinates in mm:
# x towards the fingertips, y towards the thumb (radial), z dorsal (back of the hand up).
#
# Each segment: its parent (parents first), its frame (origin = proximal joint centre,
# x = along the bone, z = the dorsal hint made orthogonal to x), a signed-distance primitive,
# joint limits for the motion scripts (degrees) and the amplitude (mm) of the pose-dependent
# skin deformation at the joint to its parent (see docs/sim.md for the formula).
#
# Primitives:  cone:  round cone from `from` (radius r0) to `to` (radius r1)
#              box:   rounded box, `min`/`max` corners in the segment frame, `rounding`
#              cylinder: elliptic cylinder along the segment x from `x0` to `x1`, radii `ry`, `rz`,
#                        rounded ends of radius `rounding`
# blends: pairs of segments whose surfaces melt together smoothly (k = blend radius, mm);
# every other pair meets with a hard union, so neighbouring fingers never fuse. Their skin is
# blended between the two segments' motions across the joint plane (skin: axial, the default
# for parent and child) or by nearness to each primitive (skin: distance).
segments:
  - {name: W,  parent: null, origin: [-62, 0, 0], x: [1, 0, 0], dorsal: [0, 0, 1],
     shape: {type: cylinder, x0: -60, x1: 10, ry: 27, rz: 19, rounding: 12},
     flex_max: 0, bulge: 0, fold: 0}
  - {name: P1, parent: W, origin: [-62, 8, 0], x: [1, 0, 0], dorsal: [0, 0, 1],
     shape: {type: box, min: [4, -9, -13], max: [90, 34, 13], rounding: 10},
     flex_max: 60, abd_max: 20, bulge: 3.5, fold: 1.2}
  - {name: P2, parent: P1, origin: [-56, -12, 0], x: [1, 0, 0], dorsal: [0, 0, 1],
     shape: {type: box, min: [4, -30, -12], max: [80, 11, 12], rounding: 10},
     flex_max: 15, abd_max: 5, bulge: 0, fold: 0}
  - {name: T3, parent: P1, origin: [-50, 22, -5], to: [-13, 48, -11], dorsal: [0, 0.55, 0.85],
     shape: {type: cone, r0: 13, r1: 10.5},
     flex_max: 40, abd_max: 30, bulge: 3.0, fold: 1.0}
  - {name: T2, parent: T3, origin: [-13, 48, -11], to: [13, 63, -15], dorsal: [0, 0.55, 0.85],
     shape: {type: cone, r0: 10, r1: 8.8},
     flex_max: 55, abd_max: 10, bulge: 2.5, fold: 1.0}
  - {name: T1, parent: T2, origin: [13, 63, -15], to: [29.5, 71.5, -17.5], dorsal: [0, 0.55, 0.85],
     shape: {type: cone, r0: 8.6, r1: 7.2},
     flex_max: 75, bulge: 2.0, fold: 0.8}
  - {name: I3, parent: P1, origin: [28, 31, 0], length: 37, angle: 5, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 9.2, r1: 8.3}, flex_max: 90, abd_max: 15, bulge: 3.0, fold: 1.2}
  - {name: I2, parent: I3, length: 22, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 8.3, r1: 7.4}, flex_max: 100, bulge: 2.5, fold: 1.0}
  - {name: I1, parent: I2, length: 17, tip: true, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 7.4, r1: 6.6}, flex_max: 70, bulge: 1.8, fold: 0.8}
  - {name: M3, parent: P1, origin: [31, 10, 0], length: 40, angle: 0, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 9.5, r1: 8.6}, flex_max: 90, abd_max: 15, bulge: 3.0, fold: 1.2}
  - {name: M2, parent: M3, length: 24, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 8.6, r1: 7.8}, flex_max: 100, bulge: 2.5, fold: 1.0}
  - {name: M1, parent: M2, length: 18, tip: true, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 7.8, r1: 6.8}, flex_max: 70, bulge: 1.8, fold: 0.8}
  - {name: R3, parent: P2, origin: [28, -11, 0], length: 38, angle: -4, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 9.0, r1: 8.1}, flex_max: 90, abd_max: 15, bulge: 3.0, fold: 1.2}
  - {name: R2, parent: R3, length: 23, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 8.1, r1: 7.2}, flex_max: 100, bulge: 2.5, fold: 1.0}
  - {name: R1, parent: R2, length: 17, tip: true, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 7.2, r1: 6.4}, flex_max: 70, bulge: 1.8, fold: 0.8}
  - {name: L3, parent: P2, origin: [21, -31, 0], length: 32, angle: -10, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 8.0, r1: 7.2}, flex_max: 90, abd_max: 20, bulge: 2.5, fold: 1.0}
  - {name: L2, parent: L3, length: 19, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 7.2, r1: 6.5}, flex_max: 100, bulge: 2.0, fold: 0.8}
  - {name: L1, parent: L2, length: 17, tip: true, dorsal: [0, 0, 1],
     shape: {type: cone, r0: 6.5, r1: 5.8}, flex_max: 70, bulge: 1.5, fold: 0.6}
blends:
  - {a: W, b: P1, k: 16}
  - {a: W, b: P2, k: 16}
  - {a: P1, b: P2, k: 8, skin: distance}   # side by side, not across a joint plane
  - {a: P1, b: T3, k: 14, skin: distance}  # the thumb web stretches, no joint plane
  - {a: T3, b: T2, k: 3}
  - {a: T2, b: T1, k: 3}
  - {a: P1, b: I3, k: 5}
  - {a: I3, b: I2, k: 3}
  - {a: I2, b: I1, k: 3}
  - {a: P1, b: M3, k: 5}
  - {a: M3, b: M2, k: 3}
  - {a: M2, b: M1, k: 3}
  - {a: P2, b: R3, k: 5}
  - {a: R3, b: R2, k: 3}
  - {a: R2, b: R1, k: 3}
  - {a: P2, b: L3, k: 5}
  - {a: L3, b: L2, k: 3}
  - {a: L2, b: L1, k: 3}
