"""Route planning through estimated currents and area-scan planning (issue 15; README "Planning")."""
