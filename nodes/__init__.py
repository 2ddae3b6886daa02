"""hyparflow node library. Kept light: importing a subpackage (e.g. ``nodes.geometry``) pulls nothing else."""
