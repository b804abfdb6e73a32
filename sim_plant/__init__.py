"""sim_plant: the kinematic unicycle of eq. (33) with disturbance injection, and its node."""
