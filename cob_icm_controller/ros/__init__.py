"""The ROS 2 edge: nodes that turn parameters into core objects and core results into topics.

Everything here imports rclpy; the control core (``cob_icm_controller.core``) never does.
One module per executable (``controller_node``, ``fake_base_node``, ``teleop_keyboard``,
``teleop_joy``, ``scenario_player``), each with one ``Node`` subclass and ``main(args=None)``;
``demo`` runs the controller, the fake base and the scenario player in one process.
"""
