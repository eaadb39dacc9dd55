"""`slam bench`, the paper's Table 2 on simulated test scenes: planning and running the runs (command), scoring them
into tables and target checks (table), and drawing top views (plot). It drives slam.pipeline like `slam run` does
and is the only part of slam/ that renders sequences and compares frontends."""
