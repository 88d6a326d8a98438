"""RF-MPC: representation-free model predictive control for quadrupeds (Ding et al., T-RO 2021)."""
