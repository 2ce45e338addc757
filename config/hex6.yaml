# A six-wheel base (illustrative, not a real robot): a 0.80 m x 0.50 m platform with three
# Care-O-bot 3 wheel modules per side, at x = 0.35, 0, -0.35 m and y = +-0.25 m, listed
# counter-clockwise from front-left. Same modules and limits as config/cob3.yaml.
# Every parameter with its unit, range and meaning: docs/parameters.md; the tests hold this
# file to that table (names, types, ranges).
/**:
  ros__parameters:
    axes_x: [0.35, 0.0, -0.35, -0.35, 0.0, 0.35]
    axes_y: [0.25, 0.25, 0.25, -0.25, -0.25, -0.25]
    wheel_radius: 0.075
    wheel_offset: 0.022
    steer_drive_coupling: 0.5
    d_max: 1.0
    max_steer_rate: 24.4
    max_steer_accel: 100.0
    max_drive_rate: 12.267
    max_drive_accel: 20.0
    steer_joints: [fl_caster_rotation_joint, ml_caster_rotation_joint, bl_caster_rotation_joint,
                   br_caster_rotation_joint, mr_caster_rotation_joint, fr_caster_rotation_joint]
    drive_joints: [fl_caster_r_wheel_joint, ml_caster_r_wheel_joint, bl_caster_r_wheel_joint,
                   br_caster_r_wheel_joint, mr_caster_r_wheel_joint, fr_caster_r_wheel_joint]
