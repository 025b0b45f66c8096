"""Shared pieces of gaze2act's Python device nodes: the message contracts of DESIGN.md §2 as the
Rust decoders (crates/messages) expect them, environment settings, and replay pacing."""
