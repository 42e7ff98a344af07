"""The physical arm: MJCF model, analytic dynamics, the CTC planner and MuJoCo execution."""
