"""Files in and out: image readers, atomic writes, the analysis output set."""
