"""The rotor of the paper: geometry, mesher, drive, loads, drum, cases."""
