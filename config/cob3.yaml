# Care-O-bot 3 mobile base: parameters for icm_controller and fake_base.
# ROS 2 parameter file: `--ros-args --params-file config/cob3.yaml`. `cob-icm sim` reads the
# same file (`--config`). Units: m, s, rad.
#
# Sources: geometry from the paper's Sec. II (steering axes at x = +-23.5 cm, y = +-18.5 cm,
# wheels 2.2 cm sideways off the steering axes); wheel radius, steer/drive coupling and rate
# limits are the Care-O-bot 3 hardware values (0.075 m; 0.5; 24.4 rad/s steer, 12.267 rad/s
# drive; the paper gives 24 rad/s as the steering maximum). Gains k_p, eta, r_0, a, b are
# the paper's Fig. 7.
# Every parameter with its unit, range and meaning: docs/parameters.md; the tests hold this
# file to that table (names, types, ranges).
/**:
  ros__parameters:
    # steering-axis positions, front-left first, then counter-clockwise (fl, bl, br, fr)
    axes_x: [0.235, -0.235, -0.235, 0.235]
    axes_y: [0.185, 0.185, -0.185, -0.185]
    wheel_radius: 0.075          # m
    wheel_offset: 0.022          # m, contact point left of the steering axis (paper: 2.2 cm)
    steer_drive_coupling: 0.5    # wheel rad per steering rad through the module's gear
    # d_max (m) scales omega into a speed (eq 3-8). The paper does not state it; 1.0 m makes
    # its Fig. 8 words fit its numbers: theta = 0.8 puts the ICM 1/tan(0.8) = 0.97 m away
    # ("forward driven left turn"), theta = 1.23 0.35 m ("tight left turn"), theta = -1.4
    # 0.17 m ("close to rotation on the spot"). The Care-O-bot 3 configuration's d0 was 1.0.
    d_max: 1.0
    max_steer_rate: 24.4         # rad/s
    # Acceleration limits are not in the paper. 100 rad/s^2 lets a steering motor reach a
    # typical 5 rad/s within one 50 ms cycle; 20 rad/s^2 at the drive is 1.5 m/s^2 at the
    # wheel, a firm but ordinary braking rate for a 180 kg service robot.
    max_steer_accel: 100.0       # rad/s^2
    max_drive_rate: 12.267       # rad/s (0.92 m/s at the wheel)
    max_drive_accel: 20.0        # rad/s^2
    steer_joints: [fl_caster_rotation_joint, bl_caster_rotation_joint,
                   br_caster_rotation_joint, fr_caster_rotation_joint]
    drive_joints: [fl_caster_r_wheel_joint, bl_caster_r_wheel_joint,
                   br_caster_r_wheel_joint, fr_caster_r_wheel_joint]

icm_controller:
  ros__parameters:
    rate_hz: 20.0                # Hz, the paper's 50 ms control step
    controller: paper            # paper | direct | sphere
    command_timeout: 0.5         # s; after it the base ramps down to rest
    feedback_timeout: 0.5        # s; joint_states older than this are stale (diagnostics)
    # input sources, highest priority first, and their priorities
    sources: [cmd_vel/joy, cmd_vel/arm, cmd_vel/nav, cmd_vel]
    priorities: [100, 50, 10, 0]
    # the message type of each source: auto follows its publishers (Twist or TwistStamped)
    source_types: [auto, auto, auto, auto]
    # trajectory: JointTrajectory on wheel_commands; forward: ros2_control forward-command
    # arrays on steer_controller/commands and drive_controller/commands
    output: trajectory
    # potential field, paper's Fig. 7
    k_p: 6.0
    eta: 8.0
    r_0: 1.4
    a: 0.5                       # rad, ellipse semi-axis along phi
    b: 0.15                      # rad, ellipse semi-axis along theta
    # Not in the paper, chosen:
    # k_nu = 4: with k_p = 6 and unit mass the (phi, theta) loop is x'' = -k_nu x' + k_p e,
    #   damping ratio k_nu / (2 sqrt(k_p)) = 0.82: near-critical, no overshoot into the
    #   repulsive regions, and k_nu * dt = 0.2 keeps the 20 Hz integration well stable.
    #   The Care-O-bot 3 configuration of the time used kv 4 as well.
    k_nu: 4.0
    # v_max = 1.5 pi rad/s: the ICM speed the paper's Fig. 6 uses for its worst-case
    #   steering rates, for which the rates stay under the limit outside the dark regions.
    v_max: 4.71238898038469
    # virtual_mass = 1: the paper integrates force as acceleration, i.e. unit mass (the
    #   later cob3 tuning's 0.25 came with other gains, kp 16, kv 4).
    virtual_mass: 1.0
    # rho is controlled on its own: proportional, with an acceleration limit below the
    # wheels' 1.5 m/s^2 so that steering has headroom
    rho_gain: 8.0                # 1/s
    rho_accel_max: 1.0           # m/s^2
    # the sphere controller (controller: sphere), past the paper; see
    # cob_icm_controller/core/controllers/sphere.py. Its own tuning, not the paper's:
    sphere_k_att: 10.0           # 1/s, geodesic attraction
    sphere_v_max: 9.42477796076938   # rad/s (3 pi), ICM speed cap on the sphere
    sphere_clearance: 0.12       # rad, keep-out round each singular point (~0.125 m ICM-axis)
    sphere_influence: 0.35       # rad, where a singular point starts to bend the path
    sphere_push: 20.0            # 1/s, push back out if ever inside the keep-out radius
    sphere_margin: 0.995         # fraction of each motor limit the planner uses
    sphere_k_near: 3.0           # 1/s, ICM speed cap per rad of distance to a singular point
    #                              (near one the steering rate is about k_near: this keeps it low)
    sphere_headroom: 0.9         # fraction of the drive-rate limit rho may use while turning
    sphere_turn_share: 0.5       # fraction of drive acceleration the ICM motion may use
    sphere_flip_margin: 0.3      # rad of steering a drive reversal must save
    sphere_flip_reach: 0.5       # rad: at speed, reverse the drives only for near reversals
    sphere_flip_speed: 0.2       # m/s: below this a drive reversal is always allowed
    sphere_points: 1             # trajectory points per command; 6 (every 10 ms) lets the wheels
                                 # agree while the ICM moves, see docs/results.md before using it

fake_base:
  ros__parameters:
    rate_hz: 100.0               # Hz, integration and joint_states rate
    delay: 0.01                  # s, command delay (the paper's simulation)
    steer_position_gain: 10.0    # 1/s, steering motors track angle with this feedback
    command_timeout: 0.5         # s; after it the wheels brake to rest within limits
    publish_clock: false         # publish /clock and run on simulated time
    real_time_factor: 1.0        # with publish_clock: 0 runs as fast as possible
