# Used when COLCON_DEFAULTS_FILE points here (scripts/env.sh does).
build:
  symlink-install: true
  base-paths: [src]
