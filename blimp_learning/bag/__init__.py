"""Recording, replaying and evaluating rosbag2 MCAP runs."""
