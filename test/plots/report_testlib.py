"""Read back a report page with the standard library's HTML parser."""

from __future__ import annotations

import base64
from html.parser import HTMLParser


class Page(HTMLParser):
    """The images, metric table and text of a report page; raises on unbalanced tags."""

    VOID = {'meta', 'img', 'br', 'hr', 'link', 'input'}

    def __init__(self, text: str) -> None:
        super().__init__()
        self.images: list[bytes] = []
        self.table: dict[str, list[str]] = {}
        self.header: list[str] = []
        self.text: list[str] = []
        self._stack: list[str] = []
        self._row: list[str] | None = None
        self._cell: list[str] | None = None
        self._table_id = None
        self.feed(text)
        self.close()
        assert not self._stack, f'unclosed tags: {self._stack}'

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag not in self.VOID:
            self._stack.append(tag)
        if tag == 'img':
            src = attrs['src']
            assert src.startswith('data:image/png;base64,'), src[:40]
            self.images.append(base64.b64decode(src.split(',', 1)[1], validate=True))
        elif tag == 'table':
            self._table_id = attrs.get('id')
        elif tag == 'tr' and self._table_id == 'metrics':
            self._row = []
        elif tag in ('td', 'th') and self._row is not None:
            self._cell = []

    def handle_endtag(self, tag):
        if tag in self.VOID:
            return
        assert self._stack and self._stack[-1] == tag, f'</{tag}> closes {self._stack[-1:]}'
        self._stack.pop()
        if tag in ('td', 'th') and self._cell is not None:
            self._row.append(''.join(self._cell).strip())
            self._cell = None
        elif tag == 'tr' and self._row is not None:
            if not self.header:
                self.header = self._row
            else:
                self.table[self._row[0]] = self._row[1:]
            self._row = None
        elif tag == 'table':
            self._table_id = None

    def handle_data(self, data):
        self.text.append(data)
        if self._cell is not None:
            self._cell.append(data)


def is_png(data: bytes) -> bool:
    """Return whether ``data`` starts as a PNG file does."""
    return data[:8] == b'\x89PNG\r\n\x1a\n'
