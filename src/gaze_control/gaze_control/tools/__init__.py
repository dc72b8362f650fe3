"""What users run: bring-up, command-line tools, experiments, benchmark and figures."""
