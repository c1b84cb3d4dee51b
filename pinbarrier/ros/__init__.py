"""pinbarrier on ROS 2 (``pip install 'pinbarrier[ros]'``): a controller node, a plant node, and the
network-namespace runner every test and demo uses. ``import pinbarrier`` never imports this package,
and this package imports ``rclpy`` only in the modules that need it (:mod:`.node`, :mod:`.sim_node`).
"""
