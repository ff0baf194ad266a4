//! The global planner: A* on an inflated grid from the known map and the scans.
