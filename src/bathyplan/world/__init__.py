"""The simulated world: seabed, survey area, vehicle, navigation and sonar."""
