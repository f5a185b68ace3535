from ltdom.cli import app

app()
