# Generated from the paper's equations by missions/make_paper_missions.py: edit that.
# The paper's spiral, eq. 37: x = 0.8 cos(0.6t), y = 0.5 sin(0.3t), z = 1.8 + 0.8t (ENU m),
# yaw 60 deg, for 20 s, sampled every 0.5 s. timed-spline (MIS_TRAJ 2) flies a smooth
# spline through the samples at t_k = the sum of the holds before item k, and feeds its
# velocity and acceleration forward to the controller. Then it lands where it ends.
# The world blows the paper's eq. 38 gusts, scaled by 0.1 (at full scale the x
# term alone exceeds what the airframe can produce; see README).
name: spiral-wind
description: eq. 37 spiral in eq. 38 wind x0.1, 20 s, as a timed spline
trajectory: timed-spline
frame: local
start_at_s: 20        # t = 0 of eq. 37 is this simulated time
takeoff_alt_m: 1.8    # climb to the spiral's start height above home first
default_yaw_deg: 60   # ENU; the takeoff gets it too, so the spiral starts on heading
disturbance: {type: eq38, scale: 0.1}
items:
  - {pos: [0.8, 0, 1.8], hold_s: 0.5}   # t = 0 s
  - {pos: [0.7643, 0.0747, 2.2], hold_s: 0.5}   # t = 0.5 s
  - {pos: [0.6603, 0.1478, 2.6], hold_s: 0.5}   # t = 1 s
  - {pos: [0.4973, 0.2175, 3], hold_s: 0.5}   # t = 1.5 s
  - {pos: [0.2899, 0.2823, 3.4], hold_s: 0.5}   # t = 2 s
  - {pos: [0.0566, 0.3408, 3.8], hold_s: 0.5}   # t = 2.5 s
  - {pos: [-0.1818, 0.3917, 4.2], hold_s: 0.5}   # t = 3 s
  - {pos: [-0.4039, 0.4337, 4.6], hold_s: 0.5}   # t = 3.5 s
  - {pos: [-0.5899, 0.466, 5], hold_s: 0.5}   # t = 4 s
  - {pos: [-0.7233, 0.4879, 5.4], hold_s: 0.5}   # t = 4.5 s
  - {pos: [-0.792, 0.4987, 5.8], hold_s: 0.5}   # t = 5 s
  - {pos: [-0.79, 0.4984, 6.2], hold_s: 0.5}   # t = 5.5 s
  - {pos: [-0.7174, 0.4869, 6.6], hold_s: 0.5}   # t = 6 s
  - {pos: [-0.5807, 0.4645, 7], hold_s: 0.5}   # t = 6.5 s
  - {pos: [-0.3922, 0.4316, 7.4], hold_s: 0.5}   # t = 7 s
  - {pos: [-0.1686, 0.389, 7.8], hold_s: 0.5}   # t = 7.5 s
  - {pos: [0.07, 0.3377, 8.2], hold_s: 0.5}   # t = 8 s
  - {pos: [0.3024, 0.2788, 8.6], hold_s: 0.5}   # t = 8.5 s
  - {pos: [0.5078, 0.2137, 9], hold_s: 0.5}   # t = 9 s
  - {pos: [0.6678, 0.1437, 9.4], hold_s: 0.5}   # t = 9.5 s
  - {pos: [0.7681, 0.0706, 9.8], hold_s: 0.5}   # t = 10 s
  - {pos: [0.7999, -0.0042, 10.2], hold_s: 0.5}   # t = 10.5 s
  - {pos: [0.7602, -0.0789, 10.6], hold_s: 0.5}   # t = 11 s
  - {pos: [0.6526, -0.1518, 11], hold_s: 0.5}   # t = 11.5 s
  - {pos: [0.4867, -0.2213, 11.4], hold_s: 0.5}   # t = 12 s
  - {pos: [0.2773, -0.2858, 11.8], hold_s: 0.5}   # t = 12.5 s
  - {pos: [0.0432, -0.3439, 12.2], hold_s: 0.5}   # t = 13 s
  - {pos: [-0.1948, -0.3943, 12.6], hold_s: 0.5}   # t = 13.5 s
  - {pos: [-0.4154, -0.4358, 13], hold_s: 0.5}   # t = 14 s
  - {pos: [-0.5989, -0.4675, 13.4], hold_s: 0.5}   # t = 14.5 s
  - {pos: [-0.7289, -0.4888, 13.8], hold_s: 0.5}   # t = 15 s
  - {pos: [-0.7938, -0.499, 14.2], hold_s: 0.5}   # t = 15.5 s
  - {pos: [-0.7878, -0.4981, 14.6], hold_s: 0.5}   # t = 16 s
  - {pos: [-0.7114, -0.486, 15], hold_s: 0.5}   # t = 16.5 s
  - {pos: [-0.5714, -0.4629, 15.4], hold_s: 0.5}   # t = 17 s
  - {pos: [-0.3804, -0.4295, 15.8], hold_s: 0.5}   # t = 17.5 s
  - {pos: [-0.1555, -0.3864, 16.2], hold_s: 0.5}   # t = 18 s
  - {pos: [0.0834, -0.3346, 16.6], hold_s: 0.5}   # t = 18.5 s
  - {pos: [0.3148, -0.2753, 17], hold_s: 0.5}   # t = 19 s
  - {pos: [0.5181, -0.2099, 17.4], hold_s: 0.5}   # t = 19.5 s
  - {pos: [0.6751, -0.1397, 17.8], hold_s: 2}   # t = 20 s
  - {type: land}
