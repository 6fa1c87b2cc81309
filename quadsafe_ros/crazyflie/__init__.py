"""crazyflie."""
