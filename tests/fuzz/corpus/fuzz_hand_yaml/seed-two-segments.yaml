segments:
  - name: hand
    parent: ""
    markers:
      - {name: RH1, position: [10, 20, 5]}
      - {name: RH2, position: [40, -20, 5]}
    reference: {rotation: [1, 0, 0, 0], translation: [0, 0, 300]}
  - name: index_3
    parent: hand
    markers:
      - {name: RI3, position: [15, 0, 8]}
    reference: {rotation: [0.7071068, 0, 0, 0.7071068], translation: [80, 30, 300]}
  - name: index_2
    parent: index_3
