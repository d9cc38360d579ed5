"""Analysis of a scenario's model without a simulation (modal properties)."""
