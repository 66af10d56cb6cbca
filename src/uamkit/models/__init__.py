"""Platform parameters, kinematic trees, and the URDF / MuJoCo models generated from them."""
