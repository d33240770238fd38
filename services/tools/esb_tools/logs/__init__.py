"""`esb log ...`: reading, summarising, plotting, exporting and recovering MCAP logs."""
