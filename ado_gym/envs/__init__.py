"""envs: see DESIGN.md section 2 (built by a later issue)."""
