"""Recording of every session event to Rerun (.rrd), MCAP and a trial journal, and reading them back."""
