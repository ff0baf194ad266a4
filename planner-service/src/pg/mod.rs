//! The Potential Gap local planner core.
