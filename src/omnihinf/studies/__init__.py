"""Studies and tools on top of the library (the library never imports them)."""
