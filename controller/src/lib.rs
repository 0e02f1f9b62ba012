//! The docking chaser's brain: vision, pose, guidance. Knows no simulator.
