"""Frame conversions at the edges: each external frame has one module here, tested both ways."""
