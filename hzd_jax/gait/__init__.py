"""HZD gait optimization with CasADi + IPOPT (offline; imports casadi)."""
