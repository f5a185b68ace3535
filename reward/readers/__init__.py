"""Readers of layer identities: QR codes (zxing-cpp) and page numbers (PP-OCRv4 via rapidocr-onnxruntime)."""
