"""The paper's LPV-MPC cascade: position law, attitude MPC, disturbance
observer and QP, each compiled twin beside its Python reference."""
