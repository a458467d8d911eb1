"""Adaptive visual position/force control (Dean-Leon et al.), trajectory designer, and the visual-servo library (IBVS, PBVS, 2.5D VS, SIPVS)."""
