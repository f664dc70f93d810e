from laserpose.cli import script

script()
