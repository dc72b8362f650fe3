"""Files and scripts: rosbag2 bags of the contract's topics and scripts of gaze targets."""
