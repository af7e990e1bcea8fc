"""Many flights: comparisons, campaigns, sweeps, the paper's reproduction."""
