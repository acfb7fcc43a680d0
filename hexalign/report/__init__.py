"""The report: Markdown from the typed results, self-contained HTML, figures."""
