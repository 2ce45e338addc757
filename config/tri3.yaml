# A three-wheel base (illustrative, not a real robot): three Care-O-bot 3 wheel modules
# 120 degrees apart on a 0.30 m circle, the first straight ahead. Same modules and limits as
# config/cob3.yaml; only the layout differs. Used to show that every part of the package
# takes any N >= 3 layout (cob-icm sim --config tri3, cob-icm bench --layouts cob3,tri3,hex6).
# Every parameter with its unit, range and meaning: docs/parameters.md; the tests hold this
# file to that table (names, types, ranges).
/**:
  ros__parameters:
    axes_x: [0.30, -0.15, -0.15]
    axes_y: [0.0, 0.259808, -0.259808]
    wheel_radius: 0.075
    wheel_offset: 0.022
    steer_drive_coupling: 0.5
    d_max: 1.0
    max_steer_rate: 24.4
    max_steer_accel: 100.0
    max_drive_rate: 12.267
    max_drive_accel: 20.0
    steer_joints: [w0_caster_rotation_joint, w1_caster_rotation_joint, w2_caster_rotation_joint]
    drive_joints: [w0_caster_r_wheel_joint, w1_caster_r_wheel_joint, w2_caster_r_wheel_joint]
