"""jackdem pipeline: site model, pile jacking, field data, comparison, reports, CLI."""
