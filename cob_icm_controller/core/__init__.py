"""The control core: pure numpy, never imports rclpy."""
