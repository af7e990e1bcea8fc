"""What acts on the vehicle from outside: the paper's disturbance, wind, faults."""
