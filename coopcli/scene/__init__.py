"""The scene layer: compiled map tables, the struct-of-arrays vehicle state, the features and THE
vehicle step (IDM, gap acceptance, the CAV controller, integration, leaders, occupancy), below
labels, prediction, simulation and training: whatever moves a vehicle uses this code."""
