# Paper, Meta-World: 6 layers, 6 heads, hidden 120 (for VIMA: 6 self- and 6 cross-attention layers).
hidden: 120
layers: 6
heads: 6
