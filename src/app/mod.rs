//! Run modes wiring the engine to its edges: live (links) and replay (tlog files).
