"""Tools around the nodes: benchmarks, scenario runs, the demo, the in-process stack, process
launching, the ROS client the tests and tools use, the generated parameter docs."""
