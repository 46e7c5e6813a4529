"""ros layer: the only place rclpy and ROS message packages are imported.

``convert`` (codec messages as rclpy messages), ``node`` (the ``segmenter`` node), ``replay``
(``cropweed replay``), and the ROS-free helpers ``params``, ``pairing``, ``stats``, ``launcher``.
Nothing is imported here, so ``params`` and ``launcher`` work without rclpy.
"""
