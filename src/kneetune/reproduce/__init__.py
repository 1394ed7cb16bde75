"""Paper tables: each runs its rows as experiments and writes Markdown, JSON and figures; one module per paper."""
