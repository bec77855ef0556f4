"""Pages drawn from data files: each kind of artefact's HTML from the data its command wrote, with plotly.js
from one shared local asset (engine.pages.document). `balance page PATH` and the service both draw them."""
