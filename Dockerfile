FROM python:3.11-slim
WORKDIR /app
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1
COPY pyproject.toml README.md alembic.ini ./
COPY solver ./solver
COPY service ./service
COPY migrations ./migrations
RUN pip install --no-cache-dir . && python -c "import solver"  # compiles the numba kernels into the image
EXPOSE 8000
CMD ["uvicorn", "service.main:app", "--host", "0.0.0.0", "--port", "8000"]
