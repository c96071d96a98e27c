"""ROS 2 outputs of a plan: a rosbag2 folder (bag.py) and live topics on the
rmw_zenoh graph (rmw_zenoh.py), both built from the messages in messages.py.

The message types are ROS 2 Jazzy's own, from rosbags' Jazzy typestore.
"""
