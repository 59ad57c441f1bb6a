//! System tests for canjoint: they cross crates and processes.
