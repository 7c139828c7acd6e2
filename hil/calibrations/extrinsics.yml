%YAML:1.0
---
frames: 149
inliers: 133
camera_in_body_position_m: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -4.3320850215762028e-06, 3.5221385196947819e-05,
       1.4029578426390790e-01 ]
camera_in_body_rpy_rad: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ -3.6508613952595056e-04, 4.5036545675398265e-01,
       -6.4520738061395601e-04 ]
hand_eye_position_m: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 1.1336181212331584e-03, -1.3985443974450854e-03,
       1.3888397461505853e-01 ]
hand_eye_rpy_rad: !!opencv-matrix
   rows: 3
   cols: 1
   dt: d
   data: [ 1.0822372418657010e-02, 4.4835995966764813e-01,
       9.3398234609651416e-03 ]
spread_m: 2.7281539611065651e-03
