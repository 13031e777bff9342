"""The paper's offline experiments (Fig. 2 and Fig. 3)."""
